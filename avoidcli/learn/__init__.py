"""What the network sees and is: the frame transforms and the model families."""
