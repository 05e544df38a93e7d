"""Write the quick-start Sedov ICs (sedov_ics.hdf5) next to this script.

Usage: python examples/sedov_small/make_ics.py [N_SIDE]   (default 32; an even number)
"""

import sys
from pathlib import Path

from pesph.quickstart import IC_NAME, make_ics

if __name__ == "__main__":
    n_side = int(sys.argv[1]) if len(sys.argv) > 1 else 32
    path = Path(__file__).resolve().parent / IC_NAME
    make_ics(path, n_side, overwrite=True)
    print(f"wrote {path} ({n_side}^3 particles)")
