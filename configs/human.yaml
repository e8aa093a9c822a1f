# The human path at the quick config's scale, with the person's stand-in (the gated human-like
# pilot, avoidcli/stages/fly.py) in the person's place: every demonstration is flown in real
# time and saved as a keystroke file that record replays; nothing is labelled after the fact.
#   bc:      its own flights of the train arenas (reaction lag, late corrections)
#   noise:   the same with DART bursts of a random command while it flies; its keys stay the labels
#   dagger*: HG-DAgger: the round's network flies, the stand-in takes over when a crash is near,
#            its takeover ticks are the labels
# Fields not set here keep the built-in defaults (configs/quick.yaml). Run: make human
# (or avoid pipeline --config configs/human.yaml); docs/HUMAN.md shows how a person does it.
run_dir: runs/human
gen_world:                 # the arenas docs/HUMAN.md's run flew (the quick defaults before the density lever):
  train_count: 6           # not yet flown by the stand-in on the quick config's 24 arenas of densities 2-4
  test_count: 100          # every variant flies 100 unseen maps: 20 could not tell bc, DART and HG-DAgger apart
  train:
    obstacle_density_max: 0.0
preprocess:
  label_lag_ms: 267      # the stand-in's 4-tick reaction: frame t takes the key pressed at t + 4
  passed_weight: 0.5     # the network ticks the stand-in let pass count at half weight: chosen on the validation
                         # corridors (best round 19/20 against 18/20 with takeover ticks alone; inside the noise)
pipeline:
  labeller: human
train:
  epochs: 8             # as docs/HUMAN.md's run trained (the quick default before it became 4)
  lr_schedule: constant  # as docs/HUMAN.md's run trained (before the quick default became cosine)
  first_conv_fp32: false # as docs/HUMAN.md's run trained (the quick default before it became true)
dagger:
  rounds: 4              # as docs/HUMAN.md's run (the quick default before it became 3)
  epochs: 3              # as docs/HUMAN.md's run trained (the quick default before it became 2)
  validation_worlds: 100 # each round also flies 100 validation corridors (their own seed, never the test worlds);
                         # the best round there is the final network: with 20, variants within a world or two of
                         # each other swapped places from run to run
