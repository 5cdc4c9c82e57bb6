"""The run machinery: assembling an agent from a config, training it with TorchRL's ``Trainer``,
its hooks, checkpoints, exact resume, stop signals, worker faults, run dirs and loggers."""
