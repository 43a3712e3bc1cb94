import sys

from demcouple.cli import main

sys.exit(main())
