description: bad scenario corpus
end: 1.0
stepSize: 0.001
system: ../open_loop
events:
  - {time: 0.5, model: rotor, variable: 'alpha[2]', action: override, value: 1.0}
