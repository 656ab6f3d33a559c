# A trained stage-2 VLA (experiment=stage2) as a policy: GR00T observations in, absolute joint-target chunks out,
# de-normalised with the statistics its checkpoint carries (gala_exp.policies.vla).
# python run.py experiment=eval evaluator=sim_mini policy=vla policy.module=<run>/checkpoints/last.ckpt
# python run.py experiment=serve_policy policy=vla policy.module=<ckpt>
_target_: gala_exp.policies.vla.VLAPolicy
_partial_: true            # a factory: each evaluation worker loads its own copy (a module does not pickle)
module: ???                # a Lightning checkpoint of experiment=stage2 (its run's .hydra/config.yaml rebuilds it)
config: null               # the run config, when the checkpoint is not inside its run directory
embodiment: gr1_fourier    # whose statistics and head slot (the checkpoint's metadata)
num_steps: null            # Euler steps (null: the head's, 4 as the released code)
noise_scale: null          # the initial noise's scale (null: the model's action_head.inference_noise_scale; 1 as the
                           # released code; 0 integrates from x_0 = 0, a *reading*)
seed: ${seed}              # noise seed; the evaluator re-seeds it per episode
weights: state_dict        # state_dict (averaged, with callbacks.ema) | current_model_state (the raw weights)
