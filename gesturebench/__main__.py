import sys

from gesturebench.cli import main

sys.exit(main())
