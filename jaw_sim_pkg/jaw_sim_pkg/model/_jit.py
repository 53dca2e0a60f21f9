"""
The one place that decides how model kernels are compiled (numba, cached on disk).

numba's on-disk cache only notices changes to the file of the cached function itself, not
to the kernels it calls from other files.  The cache therefore lives in a folder keyed by a
hash of all this package's sources: any edit to any kernel gives a fresh cache.
"""

import hashlib
import os
import pathlib

import numba

_HERE = pathlib.Path(__file__).parent
_KEY = hashlib.sha256(b''.join(p.read_bytes() for p in sorted(_HERE.glob('*.py')))).hexdigest()
_ROOT = pathlib.Path(os.environ.get('XDG_CACHE_HOME', pathlib.Path.home() / '.cache'))
numba.config.CACHE_DIR = str(_ROOT / 'jaw_sim_pkg' / 'numba' / _KEY[:16])

njit = numba.njit(cache=True, nogil=True, error_model='numpy')
njit_parallel = numba.njit(cache=True, nogil=True, parallel=True, error_model='numpy')
njit_inline = numba.njit(cache=True, nogil=True, error_model='numpy', inline='always')
