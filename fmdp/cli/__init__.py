"""The command line and what serves it: the registries of benchmarks, renderers, experiments and
commands, the runner of seeded experiment runs, and the kernel's benchmarks."""
