# Tower region 3 (geometry in towerbench.tower)
id: 3
name: region3
