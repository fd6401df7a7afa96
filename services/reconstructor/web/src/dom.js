// A tiny element builder: h('button', {class: 'x', onClick: fn}, 'text', child, [more]).

export function h(tag, attrs, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key.startsWith('on') && typeof value === 'function') {
      el.addEventListener(key.slice(2).toLowerCase(), value);
    } else if (key === 'class') {
      el.className = value;
    } else if (key === 'value' || key === 'checked') {
      el[key] = value;
    } else {
      el.setAttribute(key, value === true ? '' : String(value));
    }
  }
  append(el, children);
  return el;
}

export function append(el, children) {
  for (const child of [children].flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : String(child));
  }
  return el;
}

export function replace(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

/** An alert box in the API's words: `code` in bold, then the message. */
export function errorBox(error) {
  const code = error && error.code ? h('strong', { class: 'error-code' }, error.code, ': ') : null;
  return h('div', { class: 'error', role: 'alert' }, code, (error && error.message) || String(error));
}

/** A modal yes/no question; resolves true when confirmed. Escape or "Keep" resolves false. */
export function confirmDialog(question, confirmLabel) {
  return new Promise((resolve) => {
    const yes = h('button', { class: 'danger', value: 'yes' }, confirmLabel);
    const no = h('button', { value: 'no', autofocus: true }, 'Keep it');
    const dialog = h(
      'dialog',
      { class: 'confirm', 'aria-labelledby': 'confirm-question' },
      h('form', { method: 'dialog' }, h('p', { id: 'confirm-question' }, question), h('div', { class: 'row' }, no, yes)),
    );
    dialog.addEventListener('close', () => {
      resolve(dialog.returnValue === 'yes');
      dialog.remove();
    });
    document.body.append(dialog);
    dialog.showModal();
  });
}
