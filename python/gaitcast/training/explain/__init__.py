"""Attribution of the predicted knee angle to the model's input window (paper Section II-F,
Figs. 10 and 11): DeepLIFT (`deeplift`), per-muscle shares by gait phase (`shares`), figures
(`figures`) and the `gaitcast explain` driver (`explain`)."""
