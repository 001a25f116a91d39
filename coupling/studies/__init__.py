"""The studies of Leonardi et al. (2016) and their tools: the paper reproduction
(:mod:`~coupling.studies.reproduce`), the process-isolated sweep runner
(:mod:`~coupling.studies.sweep`), the geophone SNR analysis (:mod:`~coupling.studies.snr`), the
speed-accuracy and stability studies (:mod:`~coupling.studies.tradeoff`,
:mod:`~coupling.studies.stability`) and the physical defaults of the paper's set-up
(:mod:`~coupling.studies.parameters`).

Studies drive the model; nothing in :mod:`lbm` or the core of :mod:`coupling` imports them.
"""
