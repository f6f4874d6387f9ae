# A mission with a step from a user's package: `geff run docs/examples/geff_face_target/face_the_counter.yaml`
# with the package installed (its entry point registers `face_target`), or with it on PYTHONPATH
# and the `plugins:` line below.
name: face-the-counter
world: kitchen
plugins: [geff_face_target]
steps:
  - face_target: {text: kitchen counter}
