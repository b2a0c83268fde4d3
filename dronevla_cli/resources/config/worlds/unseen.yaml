# A held-out world for TinyVLA: the lab's room, table and person, but every object of a kind and a
# colour that no training stage saw (training used lab.yaml: cups, a mug, a bottle, a screwdriver, an
# apple, a book, a phone, a can, scissors, a ball, a banana; red, green, blue, yellow, white, orange,
# brown, black, purple). Never train on it: it measures how far the model's grasp timing carries.
#   dronevla vla dataset --episodes 160 --seed 5001 --world config/worlds/unseen.yaml --out data/unseen
#   dronevla eval --trials 40 --seed 5200 --world config/worlds/unseen.yaml --prompt "bring me the teal jar" --policy vla-only
room: {size_m: [6.0, 6.0], height_m: 3.0}
home_m: [-2.2, -2.2]
table: {center_m: [0.0, 0.0], size_m: [1.6, 0.9], height_m: 0.75, edge_band_m: 0.16}
person:
  height_m: 1.75
  body_radius_m: 0.25
  distance_from_table_m: 2.0
  distance_jitter_m: 0.2
  yaw_deg: null
  reach_m: 0.68
places:
  dropzone: [2.2, -2.2]
objects:
  - {name: teal_jar,      category: jar,     color: teal,    synonyms: [glass jar], shape: cylinder, size_m: [0.037, 0.11], mass_kg: 0.09, rgba: [0.0, 0.55, 0.55, 1]}
  - {name: pink_glass,    category: glass,   color: pink,    synonyms: [drinking glass], shape: cylinder, size_m: [0.03, 0.12], mass_kg: 0.07, rgba: [1.0, 0.55, 0.7, 1]}
  - {name: grey_thermos,  category: thermos, color: grey,    synonyms: [flask], shape: cylinder, size_m: [0.033, 0.19], mass_kg: 0.1, rgba: [0.55, 0.55, 0.58, 1]}
  - {name: lime,          category: lime,                    shape: sphere, size_m: [0.03], mass_kg: 0.06, rgba: [0.65, 0.9, 0.1, 1]}
  - {name: gold_battery,  category: battery, color: gold,    shape: box, size_m: [0.03, 0.03, 0.10], mass_kg: 0.05, rgba: [0.85, 0.65, 0.13, 1]}
  - {name: cyan_marker,   category: marker,  color: cyan,    synonyms: [felt pen], shape: box, size_m: [0.025, 0.025, 0.14], mass_kg: 0.03, rgba: [0.0, 0.85, 0.9, 1]}
  - {name: beige_vase,    category: vase,    color: beige,   shape: cylinder, size_m: [0.07, 0.2], mass_kg: 0.4, rgba: [0.9, 0.85, 0.7, 1], graspable: false}
  - {name: magenta_plum,  category: plum,    color: magenta, shape: sphere, size_m: [0.028], mass_kg: 0.05, rgba: [0.8, 0.1, 0.6, 1]}
