"""The commands: everything a user runs from the shell, on top of the package's layers.

=====================  ====================================  ==========================================
module                 console command                       job
=====================  ====================================  ==========================================
``evaluate``           ``rvas-evaluate``                     controllers side by side on a seeded suite
``training``           ``rvas-train``                        one SB3 run: checkpoints, curve, resume
``study``              ``rvas-study``                        a grid of training runs on Ray Tune
``headroom``           ``rvas-headroom``                     oracle and baselines: a task's headroom
``benchmark``          ``rvas-benchmark``                    speed ratios within one run
``soak``               (``rvas-benchmark --suite soak``)     long runs: memory, finiteness, bounds
``paper``              ``rvas-paper``                        the reference paper's figures and numbers
``estimator_report``   (``python -m ...estimator_report``)   the estimator against the truth
``demo``               ``rvas-demo``                         a drive to look at
``recordings``         (``python -m ...recordings``)         seeded trajectories to compare code by
=====================  ====================================  ==========================================

Shared services, which the commands import and which import no command:

- :mod:`~rvas_gym.experiments.seeds`: the training, validation and test seeds, kept apart;
- :mod:`~rvas_gym.experiments.harness`: an episode's metrics, a controller over a suite, bootstrap
  intervals, the normalised score, the comparison table;
- :mod:`~rvas_gym.experiments.drives`: open-loop drive schedules.

A command imports another only where it runs that command's job whole, one way: the study runs
``training.train`` per trial; the benchmark times ``training``'s PPO and ``soak``'s reliability
run; the recordings record the ``paper``'s numbers (``tests/test_layers.py`` holds these edges).
Nothing below this package imports it.
"""
