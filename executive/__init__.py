"""What the user touches: missions, natural-language tasks, the tree, the runner, reports, the CLI.

The top layer: may import every other package.
"""
