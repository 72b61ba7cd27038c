"""ERS: where to park a wheelchair so its JACO2 arm can reach a target easily.

The domain core, with no web or queue code: ``ers.scene`` (the scene model), ``ers.robot``
(the arm), ``ers.exact`` (the exact labeller), ``ers.estimate`` (the learned estimator),
``ers.learn`` (datasets, training, evaluation). See the README's package map.

Importing ``ers`` points numba's compilation cache at ``$ERS_CACHE_DIR/numba`` (default
``~/.cache/ers/numba``) unless ``NUMBA_CACHE_DIR`` is set, so the compiled forest and
sphere test are reused by every process instead of compiled again in each.
"""

import os as _os

if "NUMBA_CACHE_DIR" not in _os.environ:
    from ers.settings import core_settings as _core_settings

    _os.environ["NUMBA_CACHE_DIR"] = str(_core_settings().cache_dir / "numba")
