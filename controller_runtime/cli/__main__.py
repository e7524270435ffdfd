import sys

from controller_runtime.cli import main

sys.exit(main())
