# The human path at the quick config's scale, with the person's stand-in (the gated human-like
# pilot, avoidcli/stages/fly.py) in the person's place: every demonstration is flown in real
# time and saved as a keystroke file that record replays; nothing is labelled after the fact.
#   bc:      its own flights of the train arenas (reaction lag, late corrections)
#   noise:   the same with DART bursts of a random command while it flies; its keys stay the labels
#   dagger*: HG-DAgger: the round's network flies, the stand-in takes over when a crash is near,
#            its takeover ticks are the labels
# Fields not set here keep the built-in defaults (configs/quick.yaml): the quick config's 24 train
# arenas of densities 2-4 (the density lever of docs/ABLATION.md, +15 points on the validation
# suite with the scripted teacher; the run at 21471c2 still flew 6 arenas of density 2 and crossed
# 2/3 canonical maps with every variant but one) and its training (4 epochs, cosine schedule).
# Run: make human (or avoid pipeline --config configs/human.yaml); docs/HUMAN.md shows how a
# person does it.
run_dir: runs/human
gen_world:
  test_count: 100          # every variant flies 100 unseen maps: 20 could not tell bc, DART and HG-DAgger apart
preprocess:
  label_lag_ms: 267      # the stand-in's 4-tick reaction: frame t takes the key pressed at t + 4
  passed_weight: 0.5     # the network ticks the stand-in let pass count at half weight: chosen on the validation
                         # corridors (best round 19/20 against 18/20 with takeover ticks alone; inside the noise)
pipeline:
  labeller: human
dagger:
  rounds: 3              # the quick recipe's best round count on the validation suite (density_first_conv_fp32_rounds3,
                         # docs/ABLATION.md); at 21471c2 the stand-in's rounds 3 and 4 scored below round 2 on validation
  epochs: 2              # per warm-started round, as that recipe (the quick default of 1 is for make demo's time)
  validation_worlds: 100 # each round also flies 100 validation corridors (their own seed, never the test worlds);
                         # the best round there is the final network: with 20, variants within a world or two of
                         # each other swapped places from run to run
