# The paper's set-up: a 6 m x 6 m lab, a rectangular table in the centre with everyday objects,
# a person standing about 2 m from the table. Object placement and the person's position and
# heading are drawn from the mission seed.
room: {size_m: [6.0, 6.0], height_m: 3.0}
home_m: [-2.2, -2.2]
table: {center_m: [0.0, 0.0], size_m: [1.6, 0.9], height_m: 0.75, edge_band_m: 0.16}
person:
  height_m: 1.75
  body_radius_m: 0.25
  distance_from_table_m: 2.0
  distance_jitter_m: 0.2
  yaw_deg: null          # random heading from the seed
  reach_m: 0.68
places:
  dropzone: [2.2, -2.2]
objects:
  - {name: red_cup,     category: cup,    color: red,    shape: cylinder, size_m: [0.035, 0.10], mass_kg: 0.05, rgba: [0.85, 0.1, 0.1, 1]}
  - {name: green_cup,   category: cup,    color: green,  shape: cylinder, size_m: [0.035, 0.10], mass_kg: 0.05, rgba: [0.1, 0.7, 0.2, 1]}
  - {name: blue_cup,    category: cup,    color: blue,   shape: cylinder, size_m: [0.035, 0.10], mass_kg: 0.05, rgba: [0.1, 0.3, 0.9, 1]}
  - {name: yellow_cup,  category: cup,    color: yellow, shape: cylinder, size_m: [0.035, 0.10], mass_kg: 0.05, rgba: [0.95, 0.85, 0.1, 1]}
  - {name: white_mug,   category: mug,    color: white,  synonyms: [coffee mug], shape: cylinder, size_m: [0.04, 0.09], mass_kg: 0.08, rgba: [0.95, 0.95, 0.95, 1]}
  - {name: water_bottle, category: bottle, color: blue,  synonyms: [water bottle], shape: cylinder, size_m: [0.032, 0.20], mass_kg: 0.08, rgba: [0.3, 0.6, 1.0, 1]}
  - {name: screwdriver, category: screwdriver, color: orange, synonyms: [tool], shape: box, size_m: [0.03, 0.03, 0.16], mass_kg: 0.06, rgba: [1.0, 0.5, 0.0, 1]}
  - {name: plant,       category: plant,  color: green,  synonyms: [potted plant, flower pot], shape: cylinder, size_m: [0.06, 0.22], mass_kg: 0.3, rgba: [0.2, 0.5, 0.15, 1], graspable: false}
  - {name: apple,       category: apple,  color: red,    synonyms: [fruit], shape: sphere, size_m: [0.038], mass_kg: 0.1, rgba: [0.75, 0.05, 0.1, 1]}
  - {name: book,        category: book,   color: brown,  shape: box, size_m: [0.15, 0.04, 0.22], mass_kg: 0.12, rgba: [0.45, 0.25, 0.1, 1]}
  - {name: phone,       category: phone,  color: black,  synonyms: [smartphone, mobile phone], shape: box, size_m: [0.035, 0.075, 0.15], mass_kg: 0.08, rgba: [0.05, 0.05, 0.05, 1]}
  - {name: soda_can,    category: can,    color: red,    synonyms: [soda can, coke can], shape: cylinder, size_m: [0.033, 0.12], mass_kg: 0.05, rgba: [0.8, 0.0, 0.05, 1]}
  - {name: bowl,        category: bowl,   color: white,  shape: cylinder, size_m: [0.08, 0.06], mass_kg: 0.1, rgba: [0.9, 0.9, 0.85, 1], graspable: false}
  - {name: scissors,    category: scissors, color: purple, shape: box, size_m: [0.03, 0.03, 0.14], mass_kg: 0.05, rgba: [0.5, 0.1, 0.6, 1]}
  - {name: tennis_ball, category: ball,   color: yellow, synonyms: [tennis ball], shape: sphere, size_m: [0.033], mass_kg: 0.06, rgba: [0.8, 0.95, 0.2, 1]}
  - {name: banana,      category: banana, color: yellow, synonyms: [fruit], shape: box, size_m: [0.035, 0.035, 0.12], mass_kg: 0.1, rgba: [0.95, 0.9, 0.2, 1]}
