"""The Sobol parameter study of a scene (docs/interface.md "Study").

The study mirrors SALib's three steps, each a plain function with its inputs
explicit, so that the Snakemake rules stay thin and every step is unit-tested:

* :mod:`solver.study.config`   -- the study config: schema, defaults, and the
  scene-rule checks of the parameter bounds, before anything is run;
* :mod:`solver.study.sample`   -- SALib's scrambled Sobol sequence (Saltelli scheme);
* :mod:`solver.study.evaluate` -- one chunk of samples through the solver (or the
  Ishigami function, for tests), each sample's failure recorded, never dropped;
* :mod:`solver.study.store`    -- ``study.zarr``: written once at full shape, then
  filled in chunk-aligned regions (which is what makes resume work);
* :mod:`solver.study.runner`   -- the dask fan-out with progress, resume and
  worker-death tolerance (:mod:`solver.study.cluster`: the dask cluster, and how a step
  stops; :mod:`solver.study.progress`: the progress lines);
* :mod:`solver.study.noise`    -- the numerical noise: study samples rerun with their
  inputs moved, into ``noise.zarr``;
* :mod:`solver.study.analyze`  -- Sobol S1, ST, S2 with bootstrap intervals
  into ``sobol.zarr``, never on NaN, and their convergence with N;
* :mod:`solver.study.report`   -- the self-contained ``report.html``;
* :mod:`solver.study.rerun`    -- ``debrisflow rerun STUDY.zarr SAMPLE``.

Each step is one Snakemake rule (``workflow/rules/study.smk``) whose command is
``python -m solver.study.<module>``; ``python -m solver.study STEP ...`` runs one from the
command line.
"""
