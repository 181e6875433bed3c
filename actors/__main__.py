"""``python -m pad.actors KIND [--param k=v ...]``: the same as ``pad actor KIND ...``."""
import sys

from pad.cli import main

if __name__ == "__main__":
    sys.exit(main(["actor", *sys.argv[1:]]))
