"""The training pipeline: the data rig, grasp trials, datagen, datasets, training, clutter removal."""
