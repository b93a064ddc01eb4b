"""``python -m morph.bench.train``: the same command as ``python -m morph.bench train``."""

from morph.bench.train.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
