import sys

from vlmnav.cli.main import main

sys.exit(main())
