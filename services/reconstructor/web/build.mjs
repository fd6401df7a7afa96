// Builds the web app into the Python package (g4splat/api/web/), where the API serves it.
//   node build.mjs           build, and print each library's share of the bundle
//   node build.mjs --check   build into a scratch folder and fail if the committed bundle differs

import { build } from 'esbuild';
import { createHash } from 'node:crypto';
import { cpSync, existsSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, relative } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const target = join(here, '..', 'src', 'g4splat', 'api', 'web');
const check = process.argv.includes('--check');

function files(root) {
  if (!existsSync(root)) return [];
  return readdirSync(root, { withFileTypes: true, recursive: true })
    .filter((e) => e.isFile())
    .map((e) => relative(root, join(e.parentPath ?? e.path, e.name)))
    .sort();
}

function library(input) {
  const m = /node_modules\/((?:@[^/]+\/)?[^/]+)/.exec(input);
  return m ? m[1] : 'g4splat web app';
}

async function buildInto(out) {
  const result = await build({
    absWorkingDir: here,
    entryPoints: { app: 'src/main.js', style: 'src/app.css' },
    bundle: true,
    splitting: true,
    format: 'esm',
    target: ['es2022'],
    minify: true,
    legalComments: 'eof',
    outdir: join(out, 'assets'),
    entryNames: '[name]-[hash]',
    chunkNames: '[name]-[hash]',
    metafile: true,
    logLevel: 'warning',
  });
  const outputs = Object.entries(result.metafile.outputs);
  const name = (entry) => relative(out, outputs.find(([, o]) => o.entryPoint === entry)[0]);
  const html = readFileSync(join(here, 'src', 'index.html'), 'utf8')
    .replace('%JS%', `/${name('src/main.js')}`)
    .replace('%CSS%', `/${name('src/app.css')}`);
  writeFileSync(join(out, 'index.html'), html);
  const sizes = {};
  for (const [path, output] of outputs) {
    for (const [input, info] of Object.entries(output.inputs)) {
      const lib = library(input);
      sizes[lib] = (sizes[lib] || 0) + info.bytesInOutput;
    }
    sizes[`file ${relative(out, path)}`] = output.bytes;
  }
  return sizes;
}

const scratch = mkdtempSync(join(tmpdir(), 'g4splat-web-'));
try {
  const sizes = await buildInto(scratch);
  for (const [lib, n] of Object.entries(sizes)) console.log(`${lib.padEnd(34)} ${(n / 1024).toFixed(1).padStart(8)} KiB`);
  if (check) {
    const want = files(scratch);
    const have = files(target);
    const digest = (root, f) => createHash('sha256').update(readFileSync(join(root, f))).digest('hex');
    const problems = [
      ...want.filter((f) => !have.includes(f)).map((f) => `missing: ${f}`),
      ...have.filter((f) => !want.includes(f)).map((f) => `stale: ${f}`),
      ...want.filter((f) => have.includes(f) && digest(scratch, f) !== digest(target, f)).map((f) => `differs: ${f}`),
    ];
    if (problems.length) {
      console.error(`the committed bundle in ${relative(process.cwd(), target)} does not match the sources; run \`npm run build\` in ${relative(process.cwd(), here)}:`);
      for (const p of problems) console.error(`  ${p}`);
      process.exit(1);
    }
    console.log('the committed bundle matches the sources');
  } else {
    rmSync(target, { recursive: true, force: true });
    cpSync(scratch, target, { recursive: true });
  }
} finally {
  rmSync(scratch, { recursive: true, force: true });
}
