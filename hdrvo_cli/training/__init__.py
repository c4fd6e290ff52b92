"""Training the enhancement networks: losses, the augment-manifest dataset, the stage loop."""
