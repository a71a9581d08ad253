# The detector alone (the document's Base rows); nothing to train.
model:
  variant: base
