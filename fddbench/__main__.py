"""``python -m fddbench``."""

from .cli import main

main()
