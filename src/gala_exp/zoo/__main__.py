"""``python -m gala_exp.zoo {list,verify,show}`` (gala_exp.zoo.cli)."""

import sys

from gala_exp.zoo.cli import main

sys.exit(main())
