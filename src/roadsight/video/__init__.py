"""Chapter 4: temporal (LSTM) detectors on top of the frozen still-image detector."""
