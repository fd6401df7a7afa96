import sys

from g4splat.cli import main

sys.exit(main())
