import sys

from guidedrl.cli import main

sys.exit(main())
