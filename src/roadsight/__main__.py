"""``python -m roadsight`` is the same as the ``roadsight`` console script."""

from roadsight.cli.main import main

main()
