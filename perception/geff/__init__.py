"""GeFF neural field: RGB-D frames -> sparse latent points -> SDF, colour and language features.

The paper's model (section "Learning Scene Priors via Neural Synthesis"): a trainable CNN over
RGB-D whose output is concatenated with the teacher's 2D features (eq. 4) gives latents placed in
the world at sampled pixels; decoders conditioned only on those latents give the signed distance
(`g_geo`), a view-independent feature in the teacher's embedding space (`g_sem`) and colour;
NeuS-style volume rendering (eqs. 1, 3, 5, 6) supervises them from adjacent novel views.

Modules: `config` (GeffConfig), `latents` (LatentCloud, the scene latent and its merge),
`encoder` (f_enc), `decoders` (g_geo, g_sem + colour), `rendering` (rays, opacity, volume
rendering), `losses`, `model` (GeffModel tying them together), `checkpoint` (save/load with config
checks), `train` (the training loop), `synthetic` (analytic scenes for tests), `backend` (the
`geff` perception backend), `bench` (Table III and latency).
"""
