"""``python -m fbacodec``: the same as the ``fbacodec`` console script."""

from .cli import main

main()
