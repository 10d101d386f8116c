import sys

from anim.cli import main

sys.exit(main())
