"""The ``emlbdem validate`` and ``emlbdem bench`` commands.

Validations against published references: DEM contacts (:mod:`~coupling.checks.dem`, with the
LAMMPS cross-check :mod:`~coupling.checks.lammps`), electromagnetic point charges
(:mod:`~coupling.checks.em`), IMB drag (:mod:`~coupling.checks.imb`), the oscillating sphere
(:mod:`~coupling.checks.oscillating`) and the settling sphere of ten Cate et al. (2002) through
the coupled driver (:mod:`~coupling.checks.settling`).  Benchmarks: the plain LBM step
(:mod:`~coupling.checks.bench_lbm`), the IMB step (:mod:`~coupling.checks.bench_imb`) and the
coupled scenes (:mod:`~coupling.checks.bench_coupled`).

Checks import the model and its analytic solutions (:mod:`lbm.analytic`); the model never
imports a check.
"""
