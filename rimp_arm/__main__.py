import sys

from rimp_arm.cli import main

sys.exit(main())
