"""The pipeline's stages, one module each with one run(): gen-world, record, preprocess, train, eval, ..."""
