import sys

from .tool import _main

sys.exit(_main())
