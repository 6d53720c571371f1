# nanotrack: the config nanotrack.safetensors records (written by benchmarks/write_weights_yaml.py; the
# checkpoint is what the tracker reads). `tdatrack info nanotrack` shows it with its provenance.
track:
  window_influence: 0.455  # weight of the cosine window against the penalised score
  penalty_k: 0.055  # strength of the size / aspect-ratio change penalty
  lr: 0.37  # size update rate, further scaled by the best cell's penalised score
  context_amount: 0.5  # context added around the box: c * (w + h) on each side's length
  exemplar_size: 127  # template crop side
  instance_size: 255  # search crop side
  stride: 16  # crop pixels between output cells
  min_size: 10.0  # smallest box side after the update
  swap_rb: true  # OpenCV feeds the network RGB
  search_factor: null  # search crop side / context side; null: instance_size / exemplar_size (OpenCV 4.x: 2, integer division)
  truncate_context: false  # truncate w + h to an integer in the search crop's context (OpenCV 4.x)
  scale_penalty_ref: size  # size penalty against 'size', the box scaled into the crop, or 'position' (OpenCV 4.x's sizeCal(targetPos))
  window: sqrt  # 'sqrt': cv::createHanningWindow, sqrt of the outer product of Hann windows; 'outer': the product
  lost_score: 0.0  # under this score `update` reports the target lost (0: never, as cv2.TrackerNano's update)
