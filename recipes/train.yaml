# python -m sea_torchrl.train recipe=<name> [key=value ...]   (recipes: recipe/*.yaml)
# Root fields: sea_torchrl.train.TrainConfig (seed, device, env, mapping, planner, completion, out_dir);
# the recipe's own fields sit under recipe.* (e.g. recipe.optim.lr=1e-3), declared by its schema.
# The full config is printed and saved as <out_dir>/config.yaml.
defaults:
  - train_schema
  - env: indoor
  - recipe: ???
  - _self_
