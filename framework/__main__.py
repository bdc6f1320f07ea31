import sys

from framework.app.cli import main

sys.exit(main())
