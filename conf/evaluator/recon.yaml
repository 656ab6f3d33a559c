# Stage-1 reconstruction (gala_exp.eval.recon): the model's own validation step over the whole split, as numbers —
# decoder error with own / copied-start / shuffled codes (collapse diagnostics), loss terms, codebook perplexity
# and used codes. python run.py experiment=eval zoo=gala.mini evaluator=recon
_target_: gala_exp.eval.recon.ReconEvaluator
split: val                 # val (Lightning validate) | test (the data module's test split)
limit_batches: null        # null = every batch of the split; N = the first N (quick looks; cards use null)
metrics: null              # null = every metric the model logs; or a list of names (without the split prefix)
seed: ${seed}              # global RNGs seeded just before the pass, so publish and re-evaluation agree
trainer: {}                # extra Trainer arguments over the run's trainer group (e.g. precision)
