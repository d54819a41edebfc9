end: 1.0
events: [ {time: 0.5
