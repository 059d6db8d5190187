import sys

from sgdn.cli import main

sys.exit(main())
