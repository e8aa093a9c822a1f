"""The pipeline's stages, one module each with one ``run()``: gen-world, record, preprocess, train,
eval (and its shares on a cluster, eval_cluster), dagger, suite. What they are made of lives in the
rooms named for it: flights/ (episodes, baselines, crash forensics), formats/, learn/, sim/."""
