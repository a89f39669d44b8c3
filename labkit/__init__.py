"""labkit: from a granular-impact lab's raw records to phase diagrams and a collapse model.

Implements Takizawa, Niiya, Tanabe, Nishimori & Katsuragi, "Impact-induced collapse of an
inclined wet granular layer". Layers: ``io`` (readers) -> ``reduce`` (onset, baseline, peak)
-> ``campaign`` (tables) -> ``model`` (block model, k) -> ``figures`` / ``report`` -> ``cli``.
"""

__version__ = "0.1.0"

from .numba_cache import keep_out_of_installed_package as _keep_numba_cache_out

_keep_numba_cache_out(__file__)
