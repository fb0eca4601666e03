# recipe=completion: collect completion pairs if needed, train completion then confidence, report on val.
# Every field, its doc and its check: sea_torchrl.completion.trainer.CompletionRecipe (data: DataConfig in
# sea_torchrl.completion.data). Override as recipe.<field>=<value>, e.g. recipe.model.preset=sscnav.
# Default: 2048 train and 256 val pairs, 2 + 2 epochs of the "default" preset (docs/completion.md).
defaults:
  - /recipe_schema/completion@_here_
  - _self_

name: completion
