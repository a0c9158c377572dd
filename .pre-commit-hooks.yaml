# pre-commit hooks of fogen (https://pre-commit.com). In a firmware repository's
# .pre-commit-config.yaml:
#
#   - repo: <this repository's URL>
#     rev: <a tag or commit>
#     hooks:
#       - id: fogen-check
#         args: [plant.yaml, -o, firmware/controller]
#
# The hook fails (exit 1) and lists the files when the folder does not hold exactly
# what `fogen build plant.yaml -o firmware/controller` writes: generated code edited by
# hand, or a spec changed without regenerating. It writes nothing.
- id: fogen-check
  name: fogen build --check (generated controller matches its spec)
  entry: fogen build --check
  language: python
  pass_filenames: false
  always_run: true
