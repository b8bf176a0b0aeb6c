"""The reference SPH codes (pySPlisHSPlasH, PySPH) run the same way for every study.

``benchmarks/`` and ``validation/`` both compare telesph with them; this
package is what they share, so neither study imports the other:

- :mod:`refcodes.workers`: the parent side. :func:`~refcodes.workers.run_worker`
  runs one measurement as ``python -m MODULE 'JSON'`` in a fresh process and
  reads its result (with how busy the rest of the machine was meanwhile),
  :func:`~refcodes.workers.reference_status` says which codes are installed,
  :func:`~refcodes.workers.splash_env` the environment pySPlisHSPlasH needs
  (``LD_PRELOAD`` of the system's ``libGLdispatch.so.0``, ``OMP_NUM_THREADS``);
- :mod:`refcodes.common`: the worker side (peak memory, neighbour counts,
  package versions, the JSON-in, JSON-line-out entry point);
- the workers: :mod:`refcodes.splash` (pySPlisHSPlasH's WCSPH on telesph's 3D
  dam break), :mod:`refcodes.pysph_dam_break_3d` (PySPH's ``dam_break_3d``
  example, timed) and :mod:`refcodes.pysph_dam_break_2d` (PySPH's
  ``dam_break_2d`` example, its surge front).

The codes come from the ``reference`` extra (``pip install -e '.[reference]'``)
and are never imported by telesph itself; nothing here imports them outside a
worker process.
"""
