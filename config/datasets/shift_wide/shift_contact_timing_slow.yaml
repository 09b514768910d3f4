# Wider shift suite: contact timing on the other side of training: closing in 0.9-1.4 s (training 0.30-0.70 s)
# and a 0.5-0.8 s squeeze (training 0.15-0.40 s).
split_fractions: {train: 0.0, val: 0.0, test: 1.0}
close_s: [0.9, 1.4]
squeeze_s: [0.5, 0.8]
