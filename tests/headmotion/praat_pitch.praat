# Praat's own pitch (the reference for tests/headmotion/pitch_test.cpp): To Pitch (ac) with Praat's defaults,
# one line per frame: time (s) and f0 (Hz, 0 when unvoiced).
form Pitch
  sentence input
  sentence output
endform
sound = Read from file: input$
pitch = To Pitch (ac): 0.01, 75, 15, "no", 0.03, 0.45, 0.01, 0.35, 0.14, 600
n = Get number of frames
writeFile: output$, ""
for i to n
  t = Get time from frame number: i
  f = Get value in frame: i, "Hertz"
  if f = undefined
    f = 0
  endif
  appendFileLine: output$, fixed$ (t, 9), " ", fixed$ (f, 6)
endfor
