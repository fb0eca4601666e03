# The default simulator: procedural houses of the train split with the default noise model.
# Every field and its meaning: sea_torchrl.config.EnvConfig (override any as env.<field>=<value>).
split: train
