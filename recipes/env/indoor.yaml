# default env group: see sea_torchrl.config.EnvConfig for every field
